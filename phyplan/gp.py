"""A Gaussian process of the reward discrepancy η(A) = r_real − r_sim over normalised actions.

Hyperparameters (ARD RBF lengthscales, output scale, noise) are fitted by gpytorch once per real trial, with
priors that keep a handful of points well posed (the output scale's prior centred on the discrepancy's expected
size, ``scale``, where the caller knows it: a landing error of a few centimetres, not a reward's tenths, and the
noise's priors scaled with it);
predictions for whole batches of candidate actions then use the cached closed form in numpy, which is what a tree
search's inner loop can afford.
"""

from __future__ import annotations

import numpy as np


class DiscrepancyGP:
    """Zero-mean GP over [0, 1]^dim. ``predict`` returns (mean, std); both are 0 before any observation."""

    def __init__(self, dim: int, *, fit_steps: int = 30, scale: float | None = None):
        self.dim = dim
        self.fit_steps = fit_steps
        self.scale = scale  # the discrepancy's prior std; None: the reward's (outputscale prior mean 0.5)
        self.x = np.zeros((0, dim))
        self.y = np.zeros(0)
        self.lengthscale = np.full(dim, 0.3)
        self.outputscale = 0.1 if scale is None else scale**2
        self.noise = 1e-3
        self._chol: np.ndarray | None = None
        self._alpha: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.y)

    def reset(self) -> None:
        """Forget the observations and the fitted hyperparameters (a new context)."""
        self.__init__(self.dim, fit_steps=self.fit_steps, scale=self.scale)  # type: ignore[misc]

    def set_data(self, x: np.ndarray, y: np.ndarray) -> None:
        """Replace the observations and refit."""
        self.x = np.asarray(x, dtype=np.float64).reshape(-1, self.dim)
        self.y = np.asarray(y, dtype=np.float64).reshape(-1)
        self.fit()

    def fit(self) -> None:
        """Fit the hyperparameters by maximising the marginal likelihood (with priors), then cache the solve."""
        if len(self.y) == 0:
            self._chol = self._alpha = None
            return
        import gpytorch
        import torch

        x = torch.tensor(self.x)
        y = torch.tensor(self.y)
        # the noise in the units of the discrepancy: its priors are set for a reward (output scale 0.5) and scaled
        # with the output scale's prior (a landing error of centimetres: a noise of a reward's 0.03 would be 3 cm,
        # and the GP took most of an observed landing error for noise, correcting a third of it)
        unit = 1.0 if self.scale is None else self.scale**2 / 0.5
        likelihood = gpytorch.likelihoods.GaussianLikelihood(
            noise_prior=gpytorch.priors.GammaPrior(1.1, 1000.0 / unit),  # the fine simulator is deterministic
            noise_constraint=gpytorch.constraints.GreaterThan(1e-5 * unit),
        ).double()
        model = _ExactGP(x, y, likelihood, self.dim, self.scale).double()
        warm = self._chol is not None  # start from the previous fit: a few steps then suffice
        likelihood.noise = self.noise if warm else 1e-3 * unit
        start = max(float(np.var(self.y)), 1e-3) if self.scale is None else self.scale**2
        model.covar_module.outputscale = self.outputscale if warm else start
        model.covar_module.base_kernel.lengthscale = torch.tensor(self.lengthscale if warm else [0.3] * self.dim)
        model.train()
        likelihood.train()
        mll = gpytorch.mlls.ExactMarginalLogLikelihood(likelihood, model)
        opt = torch.optim.Adam(model.parameters(), lr=0.15)
        with gpytorch.settings.cholesky_jitter(1e-6):
            for _ in range(self.fit_steps if not warm else max(1, self.fit_steps // 2)):
                opt.zero_grad()
                loss = -mll(model(x), y)
                loss.backward()
                opt.step()
        kernel = model.covar_module
        self.lengthscale = kernel.base_kernel.lengthscale.detach().numpy().reshape(-1).astype(np.float64)
        self.outputscale = float(kernel.outputscale.detach())
        self.noise = float(likelihood.noise.detach())
        k = self._kernel(self.x, self.x) + (self.noise + 1e-9) * np.eye(len(self.y))
        self._chol = np.linalg.cholesky(k)
        self._alpha = np.linalg.solve(self._chol.T, np.linalg.solve(self._chol, self.y))

    def _kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = (a[:, None, :] - b[None, :, :]) / self.lengthscale
        return self.outputscale * np.exp(-0.5 * (d * d).sum(axis=2))

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and standard deviation of η at each row of ``x`` (B, dim)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.dim)
        if self._chol is None or self._alpha is None:
            return np.zeros(len(x)), np.zeros(len(x))
        ks = self._kernel(x, self.x)
        mean = ks @ self._alpha
        v = np.linalg.solve(self._chol, ks.T)
        var = np.maximum(self.outputscale - (v * v).sum(axis=0), 0.0)
        return mean, np.sqrt(var)


def _ExactGP(x, y, likelihood, dim, scale):
    import gpytorch

    # the outputscale's prior: mean 0.5 (rewards), or mean scale² with the same shape (a known error scale)
    outputscale_prior = gpytorch.priors.GammaPrior(2.0, 4.0 if scale is None else 2.0 / scale**2)

    class Model(gpytorch.models.ExactGP):
        def __init__(self):
            super().__init__(x, y, likelihood)
            self.mean_module = gpytorch.means.ZeroMean()
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=dim, lengthscale_prior=gpytorch.priors.GammaPrior(3.0, 10.0)),
                outputscale_prior=outputscale_prior,
            )

        def forward(self, z):
            return gpytorch.distributions.MultivariateNormal(self.mean_module(z), self.covar_module(z))

    return Model()
