"""Adaptive sliding control (eqs. 6-25) and feedback AVC with filtered-x LMS (eqs. 26-27)."""
