"""Building the FMUs: the pythonfmu kind (``pythonfmu``), the native C kind of FMI 2.0 and
FMI 3.0 (``native``, with ``fmi3_description``), and the folder they are built into (``folder``)."""
