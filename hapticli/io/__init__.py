"""File formats: contacts (PLY/CSV), meshes, and safe (atomic) output."""
