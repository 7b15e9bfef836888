"""Meshcat visualisation: live scenes (``rover-pin view``), run playback (``rover-pin playback``), HTML export."""
