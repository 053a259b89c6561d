"""latency_model/control"""
