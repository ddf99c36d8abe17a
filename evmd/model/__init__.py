"""The model: particle state, closed-form theory (Enskog, Eq. 7, Haff) and the setup that
turns a config and a start state into the engine's arrays."""
