"""The ``replay`` backend: answers trials from recorded data."""
