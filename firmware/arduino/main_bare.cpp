/* Entry point of the bare avr-gcc build (no Arduino core): the IDE's core provides main()
 * with the same setup()/loop() contract. */
void setup(void);
void loop(void);

int main(void)
{
    setup();
    for (;;)
        loop();
}
