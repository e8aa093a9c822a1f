"""On-disk formats: each module writes, reads and version-checks one kind of file."""
