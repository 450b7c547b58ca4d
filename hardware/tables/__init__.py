"""Control tables as data files (one TOML per model); a package so the files ship in wheels."""
