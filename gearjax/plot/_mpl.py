"""matplotlib, with the non-interactive `Agg` backend: the only place gearjax imports it."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.patches  # noqa: E402, F401  (class maps' legends)
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["matplotlib", "plt"]
