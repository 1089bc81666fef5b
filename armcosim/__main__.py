from .cli import run

if __name__ == "__main__":  # not when a spawned campaign worker imports the parent's main module
    run()
