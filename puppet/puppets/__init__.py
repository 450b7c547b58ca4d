"""Built-in puppet descriptions (TOML), loadable by name: `load_description("dancer")`."""
