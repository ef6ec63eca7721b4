"""Mission YAML -> frozen dataclasses, validated on load."""
