"""Acceptance runs (``fume accept SUITE.toml``): a suite of cases (vehicle × cycle × payload × fault scenario)
each recorded and replayed through the agent (or run live), judged against pass criteria, and reported as
JUnit XML, Markdown and HTML with a plot and a Rerun recording per case. ``suites/README.md`` gives the
suite format."""
