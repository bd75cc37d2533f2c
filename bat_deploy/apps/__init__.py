"""Entry points: the ``bat-deploy`` CLI and its sub-commands, ``bat-monitor``, benches and demo generators."""
