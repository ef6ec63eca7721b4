"""Mission YAML -> frozen dataclasses, validated on load.

``companion.config.mission`` holds the mission schema and ``load_mission``; this package
init stays import-free so parameter dataclasses elsewhere can use ``companion.config.fields``.
"""
