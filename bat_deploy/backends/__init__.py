"""Robot backends that are part of the runtime (the MuJoCo backend lives in ``sim2sim``)."""
