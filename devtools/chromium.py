"""Debian's Chromium, headless, with the launch flags that work on these machines (no GPU, no
network but loopback): the browser the tests, benchmarks and screenshot scripts drive."""

CHROMIUM = "/usr/bin/chromium"
#: Without the background-networking flags Chromium's own connections are refused by the
#: closed network, many at a time; launch_persistent_context takes a fresh profile folder.
CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
