"""Model exchange: meshes and glTF morph targets in, FBA face models (BIFS scenes) out."""
