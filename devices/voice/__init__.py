"""The voice: audio inputs (``audio://``, ``audiofile://``), their analysis into viseme weights, voice profiles."""
