"""The ``stiffcast`` sub-commands, one module per stage; each module's ``register`` adds its
parsers."""
