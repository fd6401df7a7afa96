"""Stage `ingest`: a scene folder, a folder of photos, a zip of either, or a video becomes one
scene folder in the contract layout, at the working resolution, EXIF orientation applied and
lens distortion removed (`work/ingest/scene/`). Every later stage reads that folder."""
