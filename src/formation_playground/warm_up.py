"""``python -m formation_playground.warm_up``: compile every entry point of the maths into
numba's cache (closed_loop.compile_in_background runs it in a child process)."""

from .closed_loop import warm_up

if __name__ == "__main__":
    warm_up()
