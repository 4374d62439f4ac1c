"""The Viser playground (installed as ``formation_playground.app``)."""
