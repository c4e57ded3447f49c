"""Plugin discovery: built-ins through entry points, clear errors, and broken plugins kept apart."""

from __future__ import annotations

import subprocess
import sys

import pytest

from phyplan.core import PluginLoadError, PluginSpec, Registry, UnknownPluginError, hookimpl, make_planner
from phyplan.core.registry import ENV_BLOCKED, ENV_DISABLE_AUTOLOAD

from .conftest import fake_distribution

GOOD_PLUGIN = """
from phyplan.core import PluginSpec, hookimpl

@hookimpl
def phyplan_planners():
    return [PluginSpec("{id}", "phyplan.plugins.planners.random_planner:RandomPlanner", "a copy")]
"""


def test_builtins_are_registered_through_entry_points():
    reg = Registry(autoload=True, blocked=())
    assert {"launch", "slide", "bounce", "bridge"} <= set(reg.ids("task"))
    assert "pybullet" in reg.ids("simulator") and "random" in reg.ids("planner")
    info = reg.get("planner", "random")
    assert info.distribution == "phyplan" and info.plugin == "builtin"


def test_unknown_id_suggests_the_closest():
    reg = Registry(autoload=True, blocked=())
    with pytest.raises(UnknownPluginError) as info:
        reg.get("task", "brige")
    msg = str(info.value)
    assert "Did you mean 'bridge'?" in msg and "launch" in msg
    with pytest.raises(UnknownPluginError, match=r"Installed planners: .*phyplan.*random"):
        reg.get("planner", "zzz")


def test_a_broken_plugin_is_reported_and_the_others_load(tmp_path, monkeypatch):
    fake_distribution(
        tmp_path,
        "fake-broken",
        {"fake_broken_mod": "raise ImportError('missing dependency foo')"},
        {"broken": "fake_broken_mod"},
    )
    fake_distribution(
        tmp_path, "fake-good", {"fake_good_mod": GOOD_PLUGIN.format(id="copycat")}, {"good": "fake_good_mod"}
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry(autoload=True, blocked=())
    assert "copycat" in reg.ids("planner") and "random" in reg.ids("planner")
    assert reg.get("planner", "copycat").distribution == "fake-good"
    [failure] = [f for f in reg.failures if f.plugin == "broken"]
    assert failure.stage == "import" and "missing dependency foo" in failure.error
    assert failure.distribution == "fake-broken"


def test_a_failing_hook_and_a_duplicate_id(tmp_path, monkeypatch):
    bad_hook = """
    from phyplan.core import hookimpl

    @hookimpl
    def phyplan_skills():
        raise RuntimeError("boom")
    """
    builtin_skills = Registry(autoload=True, blocked=()).ids("skill")
    fake_distribution(tmp_path, "fake-hook", {"fake_hook_mod": bad_hook}, {"hooky": "fake_hook_mod"})
    fake_distribution(
        tmp_path, "fake-dupe", {"fake_dupe_mod": GOOD_PLUGIN.format(id="random")}, {"dupe": "fake_dupe_mod"}
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry(autoload=True, blocked=())
    assert reg.ids("skill") == builtin_skills and "projectile" in builtin_skills
    stages = {f.plugin: (f.stage, f.error) for f in reg.failures}
    assert stages["hooky"][0] == "hook" and "boom" in stages["hooky"][1]
    assert stages["dupe"][0] == "duplicate" and "already provided by 'builtin'" in stages["dupe"][1]
    assert reg.get("planner", "random").plugin == "builtin"


def test_environment_variables(tmp_path, monkeypatch):
    fake_distribution(
        tmp_path, "fake-env", {"fake_env_mod": GOOD_PLUGIN.format(id="envplanner")}, {"envy": "fake_env_mod"}
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(ENV_DISABLE_AUTOLOAD, "1")
    reg = Registry()
    assert "envplanner" not in reg.ids("planner") and "random" in reg.ids("planner")
    monkeypatch.delenv(ENV_DISABLE_AUTOLOAD)
    monkeypatch.setenv(ENV_BLOCKED, "envy, launch")
    reg = Registry()
    assert "envplanner" not in reg.ids("planner") and "launch" not in reg.ids("task")
    assert "slide" in reg.ids("task")


class _GhostPlugin:
    @hookimpl
    def phyplan_planners(self):
        return [PluginSpec("ghost", "no_such_module_xyz:Planner")]


def test_a_target_that_fails_to_import_names_the_plugin():
    reg = Registry(autoload=False, blocked=())
    reg.register(_GhostPlugin(), name="ghostly")
    with pytest.raises(PluginLoadError, match=r"planner 'ghost' \(target 'no_such_module_xyz:Planner'"):
        make_planner("ghost", None, registry=reg)


def test_listing_plugins_imports_neither_torch_nor_pybullet():
    code = (
        "import sys; from phyplan.cli import main; main(['plugins']); "
        "assert 'torch' not in sys.modules and 'pybullet' not in sys.modules, 'heavy import'"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "pybullet" in result.stdout and "random" in result.stdout
