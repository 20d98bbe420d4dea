"""Formation strategies (placeholder package file; the seam's own comes with its branch)."""
