"""contactplan: declare a contact-rich whole-body behaviour in YAML, plan it, run it, log it."""

__version__ = "0.1.0"
