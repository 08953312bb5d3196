"""The subject model's variants by name, light to import (the command line's choices)."""

# human: example-robot-data's 42-DoF human, one rigid body per foot; human-toes: each foot with a
# passive toe joint at the metatarsal heads (forward.toes).
MODELS = ("human", "human-toes")
DEFAULT_MODEL = "human"
