"""The project-folder layer: whole-pipeline runs over a project folder."""
