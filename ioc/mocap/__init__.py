"""From a c3d to a Reference: reading, scaling, inverse kinematics, filtering, phases, inverse dynamics."""

# Where a walking trial's gait events come from (ReferenceOptions.events, `ioc reference --events`):
# kept here, free of imports, for the CLI's choices.
EVENT_SOURCES = ("auto", "c3d", "detect")
