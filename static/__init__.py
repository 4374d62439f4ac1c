"""Assets served by the playground (installed as ``formation_playground.static``)."""
