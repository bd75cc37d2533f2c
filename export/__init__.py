"""bat-export: trained torch models -> self-describing, parity-checked deployment bundles.

Subcommands (see ``docs/export.md``): ``controller`` (an nn.Module, a TorchScript file or an rsl_rl /
HumanoidVerse-style checkpoint -> ONNX with the observation normalizer folded in), ``import-onnx`` (wrap an
existing ONNX policy with a declared spec), ``default-bundle`` (the holosoma pair as a self-contained
folder) and ``switcher`` (pi_sw, the Op-VQ-VAE option model and the fusion calibration).

torch and onnx are needed only here (``pip install 'bat-deploy[export]'``); the runtime never imports them.
"""

EXPORTER = "bat-export 0.1.0"
"""Written into every manifest and graph contract this package produces."""
