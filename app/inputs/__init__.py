"""Sources of the human opponent's inputs: browser pad and keyboard, pygame wheel, script files."""
