"""Forward problem: whole-body walking optimal control of the human model with Crocoddyl."""
