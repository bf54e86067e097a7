"""Placeholder, replaced by the GA tuner."""


def main(args=None):
    raise SystemExit("quad_ga_tuner: not built yet")
