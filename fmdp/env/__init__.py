"""Any declared domain as a Gymnasium environment."""
