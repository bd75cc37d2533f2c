"""Choosing the active controller: the switcher and its guards (minimum dwell, stability gate), the
decision modes (scripted, fixed, learned), and the BAT confidence fusion."""
