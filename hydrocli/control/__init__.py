"""Controllers (discrete PID, BP-neural-network PID), closed-loop simulation, step metrics."""
