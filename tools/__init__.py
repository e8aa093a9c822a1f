"""The project's own upkeep of its documentation, outside the installed package (``pip wheel .`` leaves it
out: ``avoidcli*`` only): the generated blocks of README.md, docs/ and models/README.md written from runs'
files (results pages, timings, model cards), and the check of those blocks against git. Run from the
repository's root as ``python -m tools results ...`` and ``python -m tools docs-check ...`` (the Makefile's
``*-docs`` and ``docs-check`` targets). It imports avoidcli; avoidcli never imports it."""
