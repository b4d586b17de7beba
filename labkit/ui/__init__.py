"""What the student sees and moves: slider panels of chapters 4-6 and z-plane figures."""
