"""The estimator as an FMI 2.0 (or 3.0) co-simulation FMU, for a flight or rotor simulation
(``latency-model export-fmu``).

* :mod:`latency_model.fmu.spec`: what an FMU is, as data, read from a finished run;
* :mod:`latency_model.fmu.writer`: ``modelDescription.xml``, the C sources, the binary, the archive;
* :mod:`latency_model.fmu.export`: run the scenario and write the FMU of the kind asked for;
* ``runtime.c``: the C runtime of both kinds (no Python needed to run an FMU).
"""
