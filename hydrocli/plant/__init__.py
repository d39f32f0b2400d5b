"""Physics of the valve-controlled symmetric-cylinder force servo."""

__all__ = []
