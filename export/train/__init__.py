"""Training of the learned BAT switcher from D_Op (torch, CPU): the Op-VQ-VAE option model and its
baselines, the LSTM option predictors of the switching-accuracy table, pi_sw by behaviour cloning, the
fusion calibration, the figures, and the export into a bundle (``python -m export.train --help``)."""
