"""The model types: the vehicle, its thrusters and their failures, the current, the control
laws, and the scenario that puts them together. Frozen dataclasses with value equality."""
