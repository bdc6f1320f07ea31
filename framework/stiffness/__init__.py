"""The framework's own stiffness source, ``constant`` (the contract is
:mod:`framework.core.stiffness_source`)."""
