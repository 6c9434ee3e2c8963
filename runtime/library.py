"""Basic Motion library files (glTF 2.0 binary). Placeholder: being written (see runtime/gltf.py)."""
