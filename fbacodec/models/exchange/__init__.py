"""Model exchange formats: glTF export of animated models (:mod:`.gltf_export`)."""
