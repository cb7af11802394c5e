"""contactplan."""
