"""FMUs and systems in and out: loading FMI 2.0 and 3.0 units, exporting FMUs and SSPs."""
