"""What a run is: the scenario file's models (``scenario``), the built-in presets, the graphs,
a change of gains (``gains``), the guarantee of Proposition 15 (``guarantee``), the claims a
run must meet (``expect``) and what a run may cost (``budget``)."""
