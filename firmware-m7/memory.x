/* An STM32H7-class budget: 2 MB of flash, 1 MB of RAM. QEMU's mps2-an500 has 4 MB of SSRAM at
   both addresses, so the image runs there unchanged; the linker holds it to these sizes. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 2M
  RAM   : ORIGIN = 0x20000000, LENGTH = 1M
}
