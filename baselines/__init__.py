"""The hand-designed baseline: a coupled-oscillator trot CPG tracked by PyBullet position control."""
