"""Drawing, with no knowledge of the report: stick-skeleton renders (`poses`), matplotlib plots (`plots`), a
model's layer diagram (`diagram`) and the interactive player for JupyterLab (`player`, `show`)."""
from .player import show  # noqa: F401
