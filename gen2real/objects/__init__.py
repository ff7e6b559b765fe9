"""YCB objects: the catalogue of ids, their meshes and facts, and convex decomposition."""

from gen2real.objects.catalog import ObjectCatalog, ObjectInfo
from gen2real.objects.collision import decompose

__all__ = ["ObjectCatalog", "ObjectInfo", "decompose"]
