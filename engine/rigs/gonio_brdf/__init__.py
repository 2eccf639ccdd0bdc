"""Gonio BRDF rig (thesis ch. 5): not yet registered; see docs/gonio-brdf.md."""
