"""Built-in perception plugins: the colour detector (:mod:`.color`)."""
